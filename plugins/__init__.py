"""dtapp's built-in plugins (installed as ``dtapp.plugins``), registered like any other."""
