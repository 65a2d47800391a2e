"""The controller as an HTTP service (``dtapp serve``): routes, bodies, auth, the SQLite store
and the planning worker (docs/service.md)."""
