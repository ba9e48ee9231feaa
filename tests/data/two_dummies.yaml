name: test-two-dummies
router_listen: ["tcp/127.0.0.1:17555"]
robots:
  - {id: r1, model: RX90, camera: {id: c1}}
overhead:
  cameras:
    - {id: o1, fx: 300, fy: 300, cx: 320, cy: 240, rvec: [3.14159, 0, 0], tvec: [0, 0, 4]}
services:
  - {name: dummy_a, kind: dummy}
  - {name: dummy_b, kind: dummy}
