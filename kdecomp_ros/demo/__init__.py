"""The live recalibration demo scenario (its graph toolkit is kdecomp_ros.graph)."""
