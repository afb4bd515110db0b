// Reads the binary little-endian PLY that GET /api/v1/export?format=ply
// answers (src/graph/export/ply_export.cc): a vertex element with float
// x y z, uchar red green blue and whatever else follows (label, node_id),
// located by the header so that added properties do not break the viewer.

const TYPE_SIZES = {
  char: 1, int8: 1, uchar: 1, uint8: 1,
  short: 2, int16: 2, ushort: 2, uint16: 2,
  int: 4, int32: 4, uint: 4, uint32: 4, float: 4, float32: 4,
  double: 8, float64: 8,
};

// Returns { count, positions: Float32Array(3n), colors: Uint8Array(3n) | null,
// labels: Int32Array | null, labelNames: string[] }.
export function parsePly(buffer) {
  const bytes = new Uint8Array(buffer);
  const marker = 'end_header\n';
  // The header is ASCII and short; search its first 64 KiB.
  const head = new TextDecoder('latin1').decode(bytes.subarray(0, Math.min(bytes.length, 65536)));
  const end = head.indexOf(marker);
  if (!head.startsWith('ply\n') || end < 0) throw new Error('points: not a PLY file');
  const lines = head.slice(0, end).split('\n');
  if (!lines.includes('format binary_little_endian 1.0')) {
    throw new Error('points: PLY is not binary little-endian');
  }
  const labelNames = [];
  let count = -1;
  let inVertex = false;
  let stride = 0;
  const offsets = {};
  const types = {};
  for (const line of lines) {
    const words = line.trim().split(/\s+/);
    if (words[0] === 'comment' && words[1] === 'label') {
      labelNames[Number(words[2])] = words.slice(3).join(' ');
    } else if (words[0] === 'element') {
      inVertex = words[1] === 'vertex';
      if (inVertex) count = Number(words[2]);
    } else if (words[0] === 'property' && inVertex) {
      if (words[1] === 'list') throw new Error('points: list property in the vertex element');
      const size = TYPE_SIZES[words[1]];
      if (!size) throw new Error(`points: unknown PLY type ${words[1]}`);
      offsets[words[2]] = stride;
      types[words[2]] = words[1];
      stride += size;
    }
  }
  if (!(count >= 0) || offsets.x === undefined || offsets.y === undefined ||
      offsets.z === undefined) {
    throw new Error('points: PLY has no vertex x y z');
  }
  const body = end + marker.length;
  if (bytes.length < body + count * stride) throw new Error('points: PLY is truncated');
  const view = new DataView(buffer, body, count * stride);
  const positions = new Float32Array(3 * count);
  const hasColor = offsets.red !== undefined && offsets.green !== undefined &&
                   offsets.blue !== undefined;
  const colors = hasColor ? new Uint8Array(3 * count) : null;
  const hasLabel = offsets.label !== undefined && types.label === 'int';
  const labels = hasLabel ? new Int32Array(count) : null;
  for (let i = 0, base = 0; i < count; ++i, base += stride) {
    positions[3 * i] = view.getFloat32(base + offsets.x, true);
    positions[3 * i + 1] = view.getFloat32(base + offsets.y, true);
    positions[3 * i + 2] = view.getFloat32(base + offsets.z, true);
    if (colors) {
      colors[3 * i] = view.getUint8(base + offsets.red);
      colors[3 * i + 1] = view.getUint8(base + offsets.green);
      colors[3 * i + 2] = view.getUint8(base + offsets.blue);
    }
    if (labels) labels[i] = view.getInt32(base + offsets.label, true);
  }
  return { count, positions, colors, labels, labelNames };
}
