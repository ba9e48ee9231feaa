"""``python -m services.person_tracker --name tracker_cam1`` runs one camera's tracker."""
from middleware.service import run_main

from .service import KIND, main

run_main(KIND, main)
