"""The occflow-data command line."""
