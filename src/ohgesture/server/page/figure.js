"use strict";
// The character: the model's skeleton posed by forward kinematics from the streamed local rotations
// (quaternions w, x, y, z) and root positions, drawn as the project's mannequin (ohgesture.render.body:
// a thick stroke per bone, a disc for the head) through a perspective camera, far parts first.
window.Figure = class Figure {
  constructor(canvas, model) {
    this.context = canvas.getContext("2d");
    this.canvas = canvas;
    this.parents = model.parents;
    this.offsets = model.offsets;
    this.endSites = model.end_sites;
    this.body = model.body;
    this.sides = model.joints.map((name) => (/^(left|l_|l(?=[A-Z]))|_l$/i.test(name) ? 1
      : /^(right|r_|r(?=[A-Z]))|_r$/i.test(name) ? -1 : 0));
    const rest = this.pose(this.restFrame()).positions;
    const low = [0, 1, 2].map((a) => Math.min(...rest.map((p) => p[a])));
    const high = [0, 1, 2].map((a) => Math.max(...rest.map((p) => p[a])));
    this.target = low.map((v, a) => (v + high[a]) / 2);
    this.radius = Math.hypot(...high.map((v, a) => v - low[a])) / 2 || 1;
    this.yaw = (25 * Math.PI) / 180;
    this.pitch = (8 * Math.PI) / 180;
  }

  restFrame() {
    return { root: this.offsets[0], rotations: this.parents.map(() => [1, 0, 0, 0]) };
  }

  // Global rotations and positions (J x 4, J x 3): rotations compose down the chain, offsets turn
  // with the parent.
  pose(frame) {
    const rotations = [];
    const positions = [];
    this.parents.forEach((parent, j) => {
      const local = frame.rotations[j];
      if (parent < 0) {
        rotations.push(local);
        positions.push(frame.root.slice());
      } else {
        rotations.push(multiply(rotations[parent], local));
        const offset = rotate(rotations[parent], this.offsets[j]);
        positions.push(positions[parent].map((v, a) => v + offset[a]));
      }
    });
    return { rotations, positions };
  }

  // A point fixed in joint j's frame (an End Site, the head's centre), in the world.
  attached({ rotations, positions }, j, offset) {
    const turned = rotate(rotations[j], offset);
    return positions[j].map((v, a) => v + turned[a]);
  }

  draw(frame) {
    const { context, canvas } = this;
    context.clearRect(0, 0, canvas.width, canvas.height);
    const posed = this.pose(frame || this.restFrame());
    const shapes = this.body.bones.map(([parent, end], b) => {
      const tip = end >= 0 ? posed.positions[end] : this.attached(posed, -1 - end, this.endSites[-1 - end]);
      return { from: this.project(posed.positions[parent]), to: this.project(tip), radius: this.body.radii[b],
        side: this.sides[parent] };
    });
    if (this.body.head >= 0) {
      const centre = this.project(this.attached(posed, this.body.head, this.body.head_offset));
      shapes.push({ from: centre, to: centre, radius: this.body.head_radius, side: 0 });
    }
    shapes.sort((a, b) => a.from[2] + a.to[2] - b.from[2] - b.to[2]); // far (small depth) first
    context.lineCap = "round";
    for (const shape of shapes) {
      const scale = (shape.from[3] + shape.to[3]) / 2;
      context.strokeStyle = { 1: "#6f8fb8", "-1": "#c77b82", 0: "#8a8a84" }[shape.side];
      context.lineWidth = Math.max(1.5, 2 * shape.radius * scale);
      context.beginPath();
      context.moveTo(shape.from[0], shape.from[1]);
      context.lineTo(shape.to[0] + 0.01, shape.to[1]); // a zero-length round stroke is a disc
      context.stroke();
    }
  }

  // Orbit camera round the rest pose's centre, y up: [x, y, depth (towards the camera), pixels per unit].
  project(point) {
    const [x, y, z] = point.map((v, a) => v - this.target[a]);
    const cy = Math.cos(this.yaw), sy = Math.sin(this.yaw), cp = Math.cos(this.pitch), sp = Math.sin(this.pitch);
    const x1 = cy * x + sy * z;
    const z1 = -sy * x + cy * z;
    const y2 = cp * y - sp * z1;
    const z2 = sp * y + cp * z1;
    const distance = 3 * this.radius;
    const scale = (0.42 * this.canvas.height * distance) / (this.radius * (distance - z2));
    return [this.canvas.width / 2 + x1 * scale, this.canvas.height / 2 - y2 * scale, z2, scale];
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
