"""movgrasp."""
