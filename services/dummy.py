"""A heartbeat-only service: the smallest real service, used to test the launcher."""
from __future__ import annotations

from middleware.service import Service, ServiceConfig, run_main


def main(cfg: ServiceConfig) -> None:
    with Service(cfg) as svc:
        svc.run()


if __name__ == "__main__":
    run_main("dummy", main)
