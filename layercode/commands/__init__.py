"""One module per command group; each exposes ``register(subparsers)``.

A command's ``run(args)`` returns the process exit status. Heavy imports (numpy,
OpenCV, trimesh) happen inside ``run`` so that ``layercode --help`` stays fast.
"""
