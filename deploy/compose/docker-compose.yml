# Multi-host layout as containers: the router + overhead tracker + run-down + REST on the studio
# server, one tracker + controller pair per camera PC (pin them with placement constraints or run
# this file once per host with --profile). This file cannot run on the development machine (no
# Docker engine there); it is kept correct by reading against deploy/systemd and `studio run`.
# Image: `docker build -t studio-robocam -f deploy/compose/Dockerfile .`
x-service: &service
  image: studio-robocam:latest
  restart: unless-stopped
  network_mode: host          # FreeD over UDP and Zenoh on the studio LAN
  volumes:
    - ./studio.yaml:/etc/studio/studio.yaml:ro
    - studio-data:/opt/studio/data

services:
  router:
    <<: *service
    command: ["studio", "router", "--config", "/etc/studio/studio.yaml"]
    environment:
      STUDIO_ROUTER_CONFIG: /opt/studio/deploy/zenoh/router-lan.json5
  overhead:
    <<: *service
    command: ["studio", "run", "overhead", "--config", "/etc/studio/studio.yaml"]
    depends_on: [router]
  handover:
    <<: *service
    command: ["studio", "run", "handover", "--config", "/etc/studio/studio.yaml"]
    depends_on: [router]
  rundown:
    <<: *service
    command: ["studio", "run", "rundown", "--config", "/etc/studio/studio.yaml"]
    depends_on: [router]
  api:
    <<: *service
    command: ["studio", "run", "api", "--config", "/etc/studio/studio.yaml"]
    depends_on: [router]
  tracker_cam1:
    <<: *service
    profiles: ["camera1"]
    command: ["studio", "run", "tracker_cam1", "--config", "/etc/studio/studio.yaml"]
  controller_rx160l:
    <<: *service
    profiles: ["camera1"]
    command: ["studio", "run", "controller_rx160l", "--config", "/etc/studio/studio.yaml"]
  tracker_cam2:
    <<: *service
    profiles: ["camera2"]
    command: ["studio", "run", "tracker_cam2", "--config", "/etc/studio/studio.yaml"]
  controller_rx90:
    <<: *service
    profiles: ["camera2"]
    command: ["studio", "run", "controller_rx90", "--config", "/etc/studio/studio.yaml"]

volumes:
  studio-data: {}
