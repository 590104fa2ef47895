"""Environment checks run by `make setup`: Dr.Jit's LLVM backend and headless EGL.

Each check runs in a subprocess, because a broken LLVM aborts the whole process
("LLVM ERROR: Cannot select ... fmaximum" with Debian 12's LLVM 15).
"""

import os
import subprocess
import sys

_LLVM = """
import drjit as dr, mitsuba as mi
mi.set_variant('llvm_ad_rgb')
x = dr.maximum(dr.llvm.Float([1.0, -2.0]), 0.5)
dr.eval(x)
print('.'.join(map(str, dr.detail.llvm_version())))
"""

_EGL = """
import os
os.environ['PYOPENGL_PLATFORM'] = 'egl'
import moderngl
ctx = moderngl.create_context(standalone=True, backend='egl')
print(ctx.info['GL_RENDERER'])
"""


def _run(code: str) -> tuple[bool, str]:
    env = dict(os.environ, PYOPENGL_PLATFORM="egl")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    out = (p.stdout.strip() or p.stderr.strip().splitlines()[-1:] or [""])
    return p.returncode == 0, out if isinstance(out, str) else " ".join(out)


def main() -> int:
    ok_llvm, llvm = _run(_LLVM)
    if not ok_llvm or not llvm.startswith(("16", "17", "18", "19", "2")):
        print(f"check: Dr.Jit LLVM backend unusable ({llvm}); install Debian's libllvm19 "
              "(LLVM 15 crashes Dr.Jit 1.5)", file=sys.stderr)
        return 1
    ok_egl, gl = _run(_EGL)
    if not ok_egl:
        print(f"check: headless EGL failed ({gl}); install libegl1 libegl-mesa0 libgl1-mesa-dri",
              file=sys.stderr)
        return 1
    print(f"check: Dr.Jit LLVM {llvm}; EGL renderer {gl}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
