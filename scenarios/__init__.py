"""Simulated worlds and sensors with ground truth, scenarios, the end-to-end runner and the `trav` CLI."""

__all__: list[str] = []
