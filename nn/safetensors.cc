#include "nn/safetensors.h"

#include <algorithm>
#include <bit>
#include <climits>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <tuple>
#include <utility>

#include "common/atomic_file.h"

namespace symflow::nn {

// The data are written as the machine holds them; safetensors is little-endian.
static_assert(std::endian::native == std::endian::little,
              "safetensors I/O assumes a little-endian machine");

namespace {

// Upper bound on the header (the Rust reference implementation uses 100 MB as well): a larger
// length field means a corrupt file, and we refuse to allocate it.
constexpr uint64_t kMaxHeaderBytes = 100'000'000;

size_t dtype_size(DType d) { return d == DType::kF32 ? 4 : 8; }

std::runtime_error file_error(const std::string& path, const std::string& what) {
  return std::runtime_error("safetensors file '" + path + "': " + what);
}

std::string where(const std::string& source) {
  return source.empty() ? std::string() : " (file '" + source + "')";
}

}  // namespace

const char* dtype_name(DType d) { return d == DType::kF32 ? "F32" : "F64"; }

void SafeTensors::add_raw(const std::string& name, DType dtype, const ad::Shape& shape,
                          const void* data) {
  if (name.empty() || name == "__metadata__")
    throw std::invalid_argument("SafeTensors::add: invalid tensor name '" + name + "'");
  Entry e{dtype, shape, {}};
  const size_t bytes = static_cast<size_t>(shape.numel()) * dtype_size(dtype);
  e.bytes.resize(bytes);
  if (bytes) std::memcpy(e.bytes.data(), data, bytes);
  tensors_[name] = std::move(e);
}

const std::string& SafeTensors::meta(const std::string& key) const {
  auto it = metadata_.find(key);
  if (it == metadata_.end())
    throw std::runtime_error("safetensors: missing metadata key '" + key + "'" + where(source_));
  return it->second;
}

std::vector<std::string> SafeTensors::names() const {
  std::vector<std::string> n;
  n.reserve(tensors_.size());
  for (const auto& [k, v] : tensors_) n.push_back(k);
  return n;
}

DType SafeTensors::dtype(const std::string& name) const {
  auto it = tensors_.find(name);
  if (it == tensors_.end())
    throw std::runtime_error("safetensors: missing tensor '" + name + "'" + where(source_));
  return it->second.dtype;
}

const ad::Shape& SafeTensors::shape(const std::string& name) const {
  auto it = tensors_.find(name);
  if (it == tensors_.end())
    throw std::runtime_error("safetensors: missing tensor '" + name + "'" + where(source_));
  return it->second.shape;
}

void SafeTensors::read_raw(const std::string& name, DType dtype, const ad::Shape& shape,
                           void* out) const {
  auto it = tensors_.find(name);
  if (it == tensors_.end())
    throw std::runtime_error("safetensors: missing tensor '" + name + "'" + where(source_));
  const Entry& e = it->second;
  if (e.dtype != dtype)
    throw std::runtime_error("safetensors: tensor '" + name + "': dtype " + dtype_name(e.dtype) +
                             " in the file vs " + dtype_name(dtype) + " expected" + where(source_));
  if (e.shape != shape)
    throw std::runtime_error("safetensors: tensor '" + name + "': shape " + e.shape.str() +
                             " in the file vs " + shape.str() + " expected" + where(source_));
  if (!e.bytes.empty()) std::memcpy(out, e.bytes.data(), e.bytes.size());
}

void SafeTensors::save(const std::string& path) const {
  nlohmann::json header = nlohmann::json::object();
  uint64_t offset = 0;
  for (const auto& [name, e] : tensors_) {  // std::map: name order
    nlohmann::json shape = nlohmann::json::array();
    for (int i = 0; i < e.shape.rank; ++i) shape.push_back(e.shape.dim[i]);
    const uint64_t end = offset + e.bytes.size();
    header[name] = {
        {"dtype", dtype_name(e.dtype)}, {"shape", shape}, {"data_offsets", {offset, end}}};
    offset = end;
  }
  if (!metadata_.empty()) {
    nlohmann::json meta = nlohmann::json::object();
    for (const auto& [k, v] : metadata_) meta[k] = v;
    header["__metadata__"] = meta;
  }
  std::string text = header.dump();
  // Pad with spaces so that 8 + N, the start of the data, is a multiple of 8.
  text.append((8 - text.size() % 8) % 8, ' ');
  const uint64_t n = text.size();

  AtomicFile out(path);  // a failed write leaves no half-written file behind
  {
    std::ofstream f(out.tmp(), std::ios::binary | std::ios::trunc);
    if (!f) throw file_error(out.tmp().string(), "cannot open for writing");
    unsigned char len[8];
    for (int i = 0; i < 8; ++i) len[i] = static_cast<unsigned char>((n >> (8 * i)) & 0xff);
    f.write(reinterpret_cast<const char*>(len), 8);
    f.write(text.data(), static_cast<std::streamsize>(text.size()));
    for (const auto& [name, e] : tensors_)
      f.write(reinterpret_cast<const char*>(e.bytes.data()),
              static_cast<std::streamsize>(e.bytes.size()));
    f.flush();
    if (!f) throw file_error(path, "write failed (disk full?)");
  }
  out.commit();
}

// ---- loading: header length, header JSON, one entry per tensor, layout, data ------------------

namespace {

// Step 1: the 8-byte little-endian header length N, checked against the file size.
uint64_t read_header_length(std::istream& in, uint64_t file_size, const std::string& path) {
  if (file_size < 8)
    throw file_error(path, "truncated: " + std::to_string(file_size) +
                               " bytes, shorter than the 8-byte header length");
  unsigned char len[8];
  in.read(reinterpret_cast<char*>(len), 8);
  if (!in) throw file_error(path, "read error in the header length");
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= static_cast<uint64_t>(len[i]) << (8 * i);
  if (n > kMaxHeaderBytes)
    throw file_error(path, "corrupt: header length " + std::to_string(n) +
                               " bytes is implausible (not a safetensors file?)");
  if (n > file_size - 8)
    throw file_error(path, "truncated: header length " + std::to_string(n) + " bytes but only " +
                               std::to_string(file_size - 8) + " bytes follow");
  return n;
}

// Step 2: the header, a JSON object of N bytes.
nlohmann::json read_header_json(std::istream& in, uint64_t n, const std::string& path) {
  std::string text(n, '\0');
  in.read(text.data(), static_cast<std::streamsize>(n));
  if (!in) throw file_error(path, "read error in the header");
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& ex) {
    throw file_error(path,
                     std::string("corrupt: the header is not valid JSON (") + ex.what() + ")");
  }
  if (!header.is_object()) throw file_error(path, "corrupt: the header is not a JSON object");
  return header;
}

// The "__metadata__" entry: an object of strings.
std::map<std::string, std::string> parse_metadata(const nlohmann::json& v,
                                                  const std::string& path) {
  if (!v.is_object()) throw file_error(path, "corrupt: __metadata__ is not an object");
  std::map<std::string, std::string> meta;
  for (auto m = v.begin(); m != v.end(); ++m) {
    if (!m.value().is_string())
      throw file_error(path, "corrupt: metadata value of '" + m.key() + "' is not a string");
    meta[m.key()] = m.value().get<std::string>();
  }
  return meta;
}

// A tensor entry of the header, validated.
struct EntrySpec {
  std::string name;
  DType dtype;
  ad::Shape shape;
  uint64_t begin, end;  // byte offsets in the data section
};

// A non-negative JSON integer (a float, a negative number or anything else is refused: a
// conversion of 1e30 to an integer would be undefined).
bool json_uint(const nlohmann::json& j, uint64_t* out) {
  if (!j.is_number_unsigned()) return false;
  *out = j.get<uint64_t>();
  return true;
}

// Step 3: one tensor's entry {"dtype": ..., "shape": [...], "data_offsets": [b, e]}, checked
// against itself and the size of the data section.
EntrySpec parse_entry(const std::string& name, const nlohmann::json& v, uint64_t data_size,
                      const std::string& path) {
  const std::string t = "tensor '" + name + "'";
  if (!v.is_object()) throw file_error(path, "corrupt: " + t + ": the entry is not an object");
  for (const char* key : {"dtype", "shape", "data_offsets"})
    if (!v.contains(key)) throw file_error(path, "corrupt: " + t + ": no \"" + key + "\"");
  EntrySpec e{name, DType::kF32, {}, 0, 0};
  const nlohmann::json& dt = v["dtype"];
  if (!dt.is_string()) throw file_error(path, "corrupt: " + t + ": dtype is not a string");
  if (dt == "F32")
    e.dtype = DType::kF32;
  else if (dt == "F64")
    e.dtype = DType::kF64;
  else
    throw file_error(
        path, t + ": dtype " + dt.get<std::string>() + " is not supported (only F32 and F64)");

  const nlohmann::json& js = v["shape"];
  if (!js.is_array() || js.size() > static_cast<size_t>(ad::kMaxRank))
    throw file_error(path, "corrupt: " + t + ": shape must be an array of rank <= 4");
  e.shape.rank = static_cast<int>(js.size());
  for (int i = 0; i < e.shape.rank; ++i) {
    uint64_t d = 0;
    if (!json_uint(js[i], &d) || d > static_cast<uint64_t>(INT64_MAX))
      throw file_error(path, "corrupt: " + t + ": shape entry " + std::to_string(i) + " (" +
                                 js[i].dump() + ") is not a non-negative 64-bit integer");
    e.shape.dim[i] = static_cast<int64_t>(d);
  }
  int64_t numel = 0;
  try {
    numel = e.shape.numel_checked();
  } catch (const std::exception& ex) {
    throw file_error(path, "corrupt: " + t + ": " + ex.what());
  }
  uint64_t want = 0;
  if (__builtin_mul_overflow(static_cast<uint64_t>(numel), dtype_size(e.dtype), &want))
    throw file_error(
        path, "corrupt: " + t + " of shape " + e.shape.str() + " needs more than 2^64 bytes");

  const nlohmann::json& off = v["data_offsets"];
  if (!off.is_array() || off.size() != 2 || !json_uint(off[0], &e.begin) ||
      !json_uint(off[1], &e.end))
    throw file_error(path, "corrupt: " + t +
                               ": data_offsets must be [begin, end], two "
                               "non-negative integers");
  if (e.end < e.begin) throw file_error(path, "corrupt: " + t + " has end < begin");
  if (e.end > data_size)
    throw file_error(path, "truncated: " + t + " ends at data byte " + std::to_string(e.end) +
                               " but the file holds " + std::to_string(data_size) + " data bytes");
  if (e.end - e.begin != want)
    throw file_error(path, "corrupt: " + t + " of shape " + e.shape.str() + " " +
                               dtype_name(e.dtype) + " needs " + std::to_string(want) +
                               " bytes, offsets give " + std::to_string(e.end - e.begin));
  return e;
}

// The tensors must tile the data section exactly: sorted by offset, no hole, no overlap, no
// trailing bytes. Sorts `entries` by offset.
void check_layout(std::vector<EntrySpec>& entries, uint64_t data_size, const std::string& path) {
  std::sort(entries.begin(), entries.end(), [](const EntrySpec& a, const EntrySpec& b) {
    return std::tie(a.begin, a.end, a.name) < std::tie(b.begin, b.end, b.name);
  });
  uint64_t expect = 0;
  for (const EntrySpec& e : entries) {
    if (e.begin != expect)
      throw file_error(path, "corrupt: tensor '" + e.name + "' starts at data byte " +
                                 std::to_string(e.begin) + ", expected " + std::to_string(expect) +
                                 " (hole or overlap)");
    expect = e.end;
  }
  if (expect != data_size)
    throw file_error(path, "corrupt: " + std::to_string(data_size - expect) +
                               " trailing bytes after the last tensor");
}

}  // namespace

SafeTensors SafeTensors::load(const std::string& path) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw file_error(path, "cannot open for reading");
  const std::streamoff end = f.tellg();
  if (end < 0) throw file_error(path, "cannot determine the file size");
  f.seekg(0);
  return from_stream(f, static_cast<uint64_t>(end), path);
}

SafeTensors SafeTensors::from_stream(std::istream& in, uint64_t size, const std::string& source) {
  const uint64_t n = read_header_length(in, size, source);
  const nlohmann::json header = read_header_json(in, n, source);
  const uint64_t data_size = size - 8 - n;

  SafeTensors st;
  st.source_ = source;
  std::vector<EntrySpec> entries;
  for (auto it = header.begin(); it != header.end(); ++it) {
    if (it.key() == "__metadata__")
      st.metadata_ = parse_metadata(it.value(), source);
    else
      entries.push_back(parse_entry(it.key(), it.value(), data_size, source));
  }
  check_layout(entries, data_size, source);

  // Step 4: the data, tensor after tensor in file order (the layout check made them contiguous).
  for (const EntrySpec& e : entries) {
    Entry& dst = st.tensors_[e.name] = Entry{e.dtype, e.shape, {}};
    dst.bytes.resize(e.end - e.begin);
    if (dst.bytes.empty()) continue;
    in.read(reinterpret_cast<char*>(dst.bytes.data()),
            static_cast<std::streamsize>(dst.bytes.size()));
    if (!in) throw file_error(source, "read error in the data of tensor '" + e.name + "'");
  }
  return st;
}

}  // namespace symflow::nn
