"""Real maps turned into ``dtapp-scenario/1`` scenarios (``dtapp import``)."""
