"""The built-in heads: meshes (PLY) and painted faces (PNG), made by ``tools/make_builtin_heads.py``;
a package so installs ship them."""
