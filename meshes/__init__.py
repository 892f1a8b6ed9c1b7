"""The committed characters (one OBJ-folder rig per sub-folder), installed as ``crossmap.meshes``.

Data only: :func:`crossmap.characters.committed_meshes` finds this folder, and
``crossmap characters --out meshes`` rebuilds it.
"""
