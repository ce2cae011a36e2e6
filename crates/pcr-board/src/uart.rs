//! The board's serial port as the firmware sees it: Arduino-sized receive and
//! transmit buffers drained at the line rate (10 bits per byte), so the
//! emulator has the same bandwidth and overrun behaviour as the Mega.

use std::collections::VecDeque;

/// Receive and transmit buffer size of the Arduino Mega core's HardwareSerial.
pub const ARDUINO_BUFFER_BYTES: usize = 64;

/// A UART between the host's wire and the firmware.
#[derive(Debug)]
pub struct Uart {
    bytes_per_s: f64,
    from_host: VecDeque<u8>,
    rx_buffer: VecDeque<u8>,
    tx_buffer: VecDeque<u8>,
    to_host: Vec<u8>,
    rx_credit: f64,
    tx_credit: f64,
    rx_overruns: u64,
}

impl Uart {
    /// A UART at `baud` (8N1: ten bit times per byte).
    pub fn new(baud: u32) -> Self {
        Self {
            bytes_per_s: f64::from(baud) / 10.0,
            from_host: VecDeque::new(),
            rx_buffer: VecDeque::with_capacity(ARDUINO_BUFFER_BYTES),
            tx_buffer: VecDeque::with_capacity(ARDUINO_BUFFER_BYTES),
            to_host: Vec::new(),
            rx_credit: 0.0,
            tx_credit: 0.0,
            rx_overruns: 0,
        }
    }

    /// Bytes the host put on the line (they arrive at the line rate).
    pub fn host_send(&mut self, bytes: &[u8]) {
        self.from_host.extend(bytes);
    }

    /// Take every byte the board has finished transmitting.
    pub fn host_take(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.to_host)
    }

    /// Let `dt_s` of line time pass in both directions. Bytes arriving while
    /// the receive buffer is full are lost, as on the AVR.
    pub fn advance(&mut self, dt_s: f64) {
        self.rx_credit =
            (self.rx_credit + dt_s * self.bytes_per_s).min(ARDUINO_BUFFER_BYTES as f64);
        while self.rx_credit >= 1.0 {
            let Some(byte) = self.from_host.pop_front() else {
                self.rx_credit = 0.0;
                break;
            };
            self.rx_credit -= 1.0;
            if self.rx_buffer.len() < ARDUINO_BUFFER_BYTES {
                self.rx_buffer.push_back(byte);
            } else {
                self.rx_overruns += 1;
            }
        }
        self.tx_credit =
            (self.tx_credit + dt_s * self.bytes_per_s).min(ARDUINO_BUFFER_BYTES as f64);
        while self.tx_credit >= 1.0 {
            let Some(byte) = self.tx_buffer.pop_front() else {
                self.tx_credit = 0.0;
                break;
            };
            self.tx_credit -= 1.0;
            self.to_host.push(byte);
        }
    }

    /// Firmware side: next received byte.
    pub fn read(&mut self) -> Option<u8> {
        self.rx_buffer.pop_front()
    }

    /// Firmware side: free transmit buffer space.
    pub fn tx_space(&self) -> usize {
        ARDUINO_BUFFER_BYTES - self.tx_buffer.len()
    }

    /// Firmware side: queue bytes (beyond the free space they are discarded,
    /// which the HAL contract forbids the firmware to ask for).
    pub fn write(&mut self, bytes: &[u8]) {
        let room = self.tx_space();
        self.tx_buffer.extend(bytes.iter().take(room));
    }

    /// Bytes lost to a full receive buffer since start.
    pub fn rx_overruns(&self) -> u64 {
        self.rx_overruns
    }

    /// Forget everything in flight and buffered (board reset or unplug).
    pub fn clear(&mut self) {
        self.from_host.clear();
        self.rx_buffer.clear();
        self.tx_buffer.clear();
        self.to_host.clear();
        self.rx_credit = 0.0;
        self.tx_credit = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_cross_at_the_line_rate() {
        let mut uart = Uart::new(115_200);
        uart.host_send(&[7; 40]);
        uart.advance(0.001); // 11.52 byte times
        let mut got = 0;
        while uart.read().is_some() {
            got += 1;
        }
        assert_eq!(got, 11);
        uart.write(&[1, 2, 3]);
        uart.advance(0.0001); // one byte time and a bit
        assert_eq!(uart.host_take(), vec![1]);
        uart.advance(0.001);
        assert_eq!(uart.host_take(), vec![2, 3]);
    }

    #[test]
    fn a_full_receive_buffer_loses_bytes() {
        let mut uart = Uart::new(1_000_000);
        uart.host_send(&[0; 200]);
        for _ in 0..10 {
            uart.advance(0.001);
        }
        assert_eq!(uart.rx_overruns(), 200 - ARDUINO_BUFFER_BYTES as u64);
        assert_eq!(uart.tx_space(), ARDUINO_BUFFER_BYTES);
    }
}
