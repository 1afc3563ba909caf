//! holdfast: dynamic positioning for underactuated boats, as a MAVLink companion.
