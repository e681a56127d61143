"""nonholonomic-envs: Gymnasium environments for the nonholonomic mechanical systems of
De Luca & Oriolo, "Modeling and Control of Nonholonomic Mechanical Systems" (chapter 7).

Importing the package registers every env (Gymnasium 1.x has no plugin entry points), so
`gym.make("Unicycle-v0")` works after `import nonholonomic_envs`, and
`gym.make("nonholonomic_envs:Unicycle-v0")` imports it for you.
"""

from nonholonomic_envs.envs.registry import register_all as _register_all

__version__ = "0.1.0"

_register_all()

__all__ = ["__version__"]
