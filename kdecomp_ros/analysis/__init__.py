"""Offline analysis of recorded runs: bag contents -> curves, plots and a report."""
