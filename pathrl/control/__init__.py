"""Classical control: LQR from python-control, PID, and a pure-pursuit tracker."""
