"""Open a BVH in Blender (headless) and print the world position of every bone head at chosen frames, as JSON.

Proves that a BVH written by mosyn opens in an animation tool, and lets the tests compare Blender's forward
kinematics with ours. Usage:

    blender -b --factory-startup --python scripts/blender_check.py -- FILE.bvh OUT.json [FRAME ...]

Frames are 0-based BVH frames (default: 0, the middle and the last). The import uses axis_forward='Y',
axis_up='Z' and scale 1, so Blender's world coordinates are the BVH's own.
"""
import builtins
import json
import sys

import bpy

# Blender 3.4's BVH importer opens files with mode 'rU', which this Python rejects.
_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    return _open(file, mode.replace("U", ""), *args, **kwargs)


builtins.open = _open_without_u

argv = sys.argv[sys.argv.index("--") + 1:]
path, out = argv[0], argv[1]
bpy.ops.import_anim.bvh(filepath=path, axis_forward="Y", axis_up="Z", global_scale=1.0,
                        rotate_mode="NATIVE", use_fps_scale=False, update_scene_duration=True)
arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
scene = bpy.context.scene
first = scene.frame_start
n = scene.frame_end - scene.frame_start + 1
frames = [int(f) for f in argv[2:]] or [0, n // 2, n - 1]
result = {"bones": [b.name for b in arm.pose.bones], "frames": {}, "frame_count": n}
for f in frames:
    scene.frame_set(first + f)
    result["frames"][str(f)] = {b.name: list(arm.matrix_world @ b.head) for b in arm.pose.bones}
with _open(out, "w") as fh:
    json.dump(result, fh)
print(f"blender_check: {len(result['bones'])} bones, {n} frames -> {out}")
