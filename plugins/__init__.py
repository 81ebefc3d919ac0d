"""swarmkit's built-in mechanisms, each a plugin module.

Every module here is registered through the `swarmkit.plugins` entry point
group in pyproject.toml, exactly as a third-party plugin would be.
"""
