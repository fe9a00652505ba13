"use strict";
// The character: the model's skeleton posed by forward kinematics from the streamed local rotations
// (quaternions w, x, y, z) and root positions, drawn as a stick figure through a perspective camera.
window.Figure = class Figure {
  constructor(canvas, model) {
    this.context = canvas.getContext("2d");
    this.canvas = canvas;
    this.parents = model.parents;
    this.offsets = model.offsets;
    this.names = model.joints;
    const rest = this.pose({ root: model.offsets[0], rotations: model.parents.map(() => [1, 0, 0, 0]) });
    const low = [0, 1, 2].map((a) => Math.min(...rest.map((p) => p[a])));
    const high = [0, 1, 2].map((a) => Math.max(...rest.map((p) => p[a])));
    this.target = low.map((v, a) => (v + high[a]) / 2);
    this.radius = Math.hypot(...high.map((v, a) => v - low[a])) / 2 || 1;
    this.yaw = (25 * Math.PI) / 180;
    this.pitch = (8 * Math.PI) / 180;
  }

  // Global positions (J x 3): rotations compose down the chain, offsets turn with the parent.
  pose(frame) {
    const global = [];
    const positions = [];
    this.parents.forEach((parent, j) => {
      const local = frame.rotations[j];
      if (parent < 0) {
        global.push(local);
        positions.push(frame.root.slice());
      } else {
        global.push(multiply(global[parent], local));
        const offset = rotate(global[parent], this.offsets[j]);
        positions.push(positions[parent].map((v, a) => v + offset[a]));
      }
    });
    return positions;
  }

  draw(frame) {
    const { context, canvas } = this;
    context.clearRect(0, 0, canvas.width, canvas.height);
    if (!frame) return;
    const points = this.pose(frame).map((p) => this.project(p));
    context.lineWidth = 3;
    context.lineCap = "round";
    this.parents.forEach((parent, j) => {
      if (parent < 0) return;
      const side = /^(left|l_|l(?=[A-Z]))/i.test(this.names[j]) ? "#2c6fbb"
        : /^(right|r_|r(?=[A-Z]))/i.test(this.names[j]) ? "#d1495b" : "#3a3a3a";
      context.strokeStyle = side;
      context.beginPath();
      context.moveTo(points[parent][0], points[parent][1]);
      context.lineTo(points[j][0], points[j][1]);
      context.stroke();
    });
  }

  // Orbit camera round the rest pose's centre, y up; the figure fills most of the canvas.
  project(point) {
    const [x, y, z] = point.map((v, a) => v - this.target[a]);
    const cy = Math.cos(this.yaw), sy = Math.sin(this.yaw), cp = Math.cos(this.pitch), sp = Math.sin(this.pitch);
    const x1 = cy * x + sy * z;
    const z1 = -sy * x + cy * z;
    const y2 = cp * y - sp * z1;
    const z2 = sp * y + cp * z1;
    const distance = 3 * this.radius;
    const scale = (0.45 * this.canvas.height * distance) / (this.radius * (distance - z2));
    return [this.canvas.width / 2 + x1 * scale, this.canvas.height / 2 - y2 * scale];
  }
};

function multiply([aw, ax, ay, az], [bw, bx, by, bz]) {
  return [
    aw * bw - ax * bx - ay * by - az * bz,
    aw * bx + ax * bw + ay * bz - az * by,
    aw * by - ax * bz + ay * bw + az * bx,
    aw * bz + ax * by - ay * bx + az * bw,
  ];
}

function rotate(q, [x, y, z]) {
  const [, rx, ry, rz] = multiply(multiply(q, [0, x, y, z]), [q[0], -q[1], -q[2], -q[3]]);
  return [rx, ry, rz];
}
