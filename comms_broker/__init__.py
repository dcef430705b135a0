"""The radio: forwards robots' messages only where the comms model links them (`python -m comms_broker`)."""
