"""The two FMUs of the project: physics cores plus thin FMI 2.0 adapters."""
