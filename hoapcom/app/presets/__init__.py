"""Run configurations a new training run can start from (``--preset NAME``)."""
