"""radiosity: global illumination by the radiosity method.

The data flow is one way: scene -> mesh -> form factors -> solution -> shading
-> outputs. Each stage is a subpackage taking and returning plain data.
"""

__version__ = "0.1.0"
