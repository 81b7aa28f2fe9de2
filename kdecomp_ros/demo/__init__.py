"""The live recalibration demo: node processes, a client node, and the scenario."""
