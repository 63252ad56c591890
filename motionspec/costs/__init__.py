"""Built-in cost terms (registered under the ``motionspec.costs`` entry point group)."""
