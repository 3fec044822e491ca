"""The built-in lock layouts (hglayout JSON), made by ``tools/make_layouts.py``; a package so installs ship them."""
