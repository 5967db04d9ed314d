"""The flight-log format: the one definition of every log topic, field, unit and encoding.

A wire contract, like a MAVLink dialect: the vehicle (``sitl``) writes it, the ground side (``gcs_scripts``)
reads it, and neither knows the other. Pure data plus helpers that derive from it (JSON Schemas); it imports
nothing from the project. See docs/logging.md ("Where the schema lives").
"""
