"""Makes tests/data/draco/sphere_int16.drc: the suite's twin sphere (renderer.builtins sphere,
detail 2) as a Draco stream whose POSITION attribute is stored as 16-bit integers, the way
Draco encoders write KHR_mesh_quantization's normalized SHORT positions (q = round(p * 32767)),
with float normals. DracoPy, which the suite otherwise encodes with, stores floats only, and
three.js draws a float-stored stream behind a SHORT accessor wrongly, so the viewer reference
needs this one. Made once with npm's draco3d encoder (Google's own, built to WebAssembly) and
committed: the suite needs neither Node nor draco3d.

Run: python3 scripts/make_draco_fixture.py   (needs node and npm; fetches draco3d 1.5.7)
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "tests" / "data" / "draco" / "sphere_int16.drc"

ENCODE = """
const draco3d = require('draco3d');
const src = JSON.parse(require('fs').readFileSync(0, 'utf8'));
draco3d.createEncoderModule({}).then((m) => {
  const builder = new m.MeshBuilder();
  const mesh = new m.Mesh();
  const n = src.pos.length / 3;
  builder.AddFacesToMesh(mesh, src.faces.length / 3, new Uint32Array(src.faces));
  const pos = builder.AddInt16Attribute(mesh, m.POSITION, n, 3, new Int16Array(src.pos));
  const nor = builder.AddFloatAttributeToMesh(mesh, m.NORMAL, n, 3, new Float32Array(src.nor));
  const encoder = new m.Encoder();
  encoder.SetEncodingMethod(m.MESH_SEQUENTIAL_ENCODING);  // keeps the vertex order
  const out = new m.DracoInt8Array();
  const size = encoder.EncodeMeshToDracoBuffer(mesh, out);
  if (size <= 0) throw new Error('draco encoding failed');
  const bytes = Buffer.alloc(size);
  for (let i = 0; i < size; i++) bytes[i] = out.GetValue(i) & 0xff;
  process.stdout.write(JSON.stringify({ ids: { POSITION: pos, NORMAL: nor },
    data: bytes.toString('base64') }));
});
"""


def main() -> int:
    sys.path.insert(0, str(ROOT))
    from renderer import builtins

    sphere = builtins.builtin("sphere", 2)
    q = np.round(sphere.positions * 32767).astype(np.int16)
    src = {
        "pos": q.reshape(-1).tolist(),
        "nor": sphere.normals.astype(np.float32).reshape(-1).tolist(),
        "faces": sphere.indices.reshape(-1).astype(int).tolist(),
    }
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["npm", "install", "--silent", "draco3d@1.5.7"], cwd=tmp, check=True)
        done = subprocess.run(
            ["node", "-e", ENCODE], cwd=tmp, input=json.dumps(src), capture_output=True,
            text=True, check=True,
        )  # fmt: skip
    result = json.loads(done.stdout)
    import base64

    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_bytes(base64.b64decode(result["data"]))
    print(f"{OUT}: {OUT.stat().st_size} bytes, attribute ids {result['ids']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
