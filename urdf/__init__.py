"""Robot descriptions shipped with hoapcom (installed as the package ``hoapcom.urdf``)."""
