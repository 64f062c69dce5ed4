"""sitl: a batched multirotor simulator that writes real ArduPilot logs and flies live over MAVLink."""
