from middleware.service import run_main

from .service import main

run_main("overhead_tracker", main)
