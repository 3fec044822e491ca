"""Batch simulation of hair chains: the database nodes, the static model, the numpy reference and the OpenCL kernels."""

# node type sim.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("batch", "load_db", "save_db")
