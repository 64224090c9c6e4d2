"""The lab bench: what measures the package or plans GPU sessions, not what users run (README.md here)."""
