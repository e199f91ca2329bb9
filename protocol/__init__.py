"""The MAVLink 2 dialect between mowerd and the motor controller.

``protocol/mower.xml`` (includes common.xml) is the source; ``make generate``
turns it into ``protocol.generated.mower`` with pymavlink's mavgen.
``protocol.codec`` wraps the generated ``MAVLink`` class; ``protocol.encode``
turns perception results into messages.
"""
