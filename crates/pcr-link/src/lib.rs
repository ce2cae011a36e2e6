//! The actuator-board wire protocol (COBS frames with CRC, sans-IO codec) and its serial transport.
