"""NGSIM data: readers for every format, event extraction, de-duplication, the canonical catalogue and its split."""
