"""Does a retarget look simulated? Scenes built another way than the demo's, each with a
re-simulation of the garment on the target and that re-simulation's own spread, and a table of
how each product row compares (``python -m bench.looks_simulated``, ``make quality``).

The modules, each one job:

- scenes.py: the cases (who wears what, doing what), as frozen specs;
- skeletons.py: joints, proportions and skin radii (numpy); bodies.py: Skin-modifier bodies
  skinned to their armatures; motions.py: procedural motions and keying; mocap.py: the
  motion-capture clip (a PyPI package's test file, pinned) on rigs of any proportions;
- garments.py: skirts, capes and layers as grids clear of the body (numpy); tubes.py: a
  long-sleeved top and trousers, tubes sewn together, each vertex labelled with its part;
- blender_parts.py: meshes, cloth and collision modifiers, bakes; build.py: one case's scene
  (source simulated, targets fitted, re-simulated and re-simulated from 1 mm of noise);
  demo_outfit.py: the demo's outfit with its spread added; extract.py: what a scene plays, kept
  as arrays; cache.py: built scenes kept by a hash of their sources;
- product.py: the product's rows (its command with extra flags) and their PC2 files;
- measures.py (numpy) and surfaces.py (BVH trees): the measures; evaluate.py: one target's
  rows measured; table.py: the table; pictures.py: contact sheets and per-frame plots.

The spread is the honest floor: cloth is chaotic, so a re-simulation started from its dressed
garments moved 1 mm (seeded) drifts from the unmoved one by this much; a retarget cannot be
asked to come closer to the re-simulation than that.
"""
