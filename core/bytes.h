#pragma once
/// Byte sizes: parsing and printing budgets ("256M", "1.5 GiB"), and the memory of this process
/// and this machine.
#include <cstdint>
#include <string>

namespace brickray {

/// Peak resident set size of this process in bytes (getrusage).
uint64_t peakRssBytes();
/// Current resident set size of this process in bytes (/proc/self/statm).
uint64_t currentRssBytes();
/// Physical memory of this machine in bytes (8 GiB when the system does not say).
uint64_t physicalMemoryBytes();
/// Parses sizes such as "256M", "2G", "1.5GiB", "4096"; throws UsageError.
uint64_t parseByteSize(const std::string& text);
/// Formats a byte count as "12.3 MiB".
std::string formatBytes(double bytes);

}  // namespace brickray
