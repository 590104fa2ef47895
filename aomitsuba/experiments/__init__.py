"""Experiments behind the committed reports: library code that ``scripts/`` wrap with argparse."""
