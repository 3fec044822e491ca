"""The built-in heads: meshes (PLY) and painted faces (PNG), made by ``_make_builtin_heads``; a package so installs ship them."""
