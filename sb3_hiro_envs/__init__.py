"""Gymnasium environments of the HIRO paper (filled in by the environments work)."""
