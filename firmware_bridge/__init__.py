"""The serial link to the motor controller: link backends, the writer/reader, the stop command, the mock controller."""
