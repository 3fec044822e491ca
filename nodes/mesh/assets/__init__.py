"""The built-in head meshes (PLY), made by ``_make_builtin_heads``; a package so installs ship them."""
