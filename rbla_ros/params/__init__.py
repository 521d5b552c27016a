"""Parameters (pure core).

The ParamSpec tables, the typed settings built from them, and finding the config files.
"""
