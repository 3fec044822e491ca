"""Batch simulation of hair chains: the static model, the numpy reference, the OpenCL kernels and the HC16 bench."""
