#include "nn/safetensors.h"

#include <algorithm>
#include <bit>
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

SafeTensors SafeTensors::load(const std::string& path) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw file_error(path, "cannot open for reading");
  const uint64_t file_size = static_cast<uint64_t>(f.tellg());
  f.seekg(0);
  if (file_size < 8)
    throw file_error(path, "truncated: " + std::to_string(file_size) +
                               " bytes, shorter than the 8-byte header length");
  unsigned char len[8];
  f.read(reinterpret_cast<char*>(len), 8);
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= static_cast<uint64_t>(len[i]) << (8 * i);
  if (n > kMaxHeaderBytes)
    throw file_error(path, "corrupt: header length " + std::to_string(n) +
                               " bytes is implausible (not a safetensors file?)");
  if (n > file_size - 8)
    throw file_error(path, "truncated: header length " + std::to_string(n) + " bytes but only " +
                               std::to_string(file_size - 8) + " bytes follow");
  std::string text(n, '\0');
  f.read(text.data(), static_cast<std::streamsize>(n));
  if (!f) throw file_error(path, "read error in the header");
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(text);
  } catch (const std::exception& ex) {
    throw file_error(path,
                     std::string("corrupt: the header is not valid JSON (") + ex.what() + ")");
  }
  if (!header.is_object()) throw file_error(path, "corrupt: the header is not a JSON object");

  const uint64_t data_size = file_size - 8 - n;
  SafeTensors st;
  st.source_ = path;
  // (begin, end, name) of every tensor, to check that the data has no holes or overlaps.
  std::vector<std::tuple<uint64_t, uint64_t, std::string>> ranges;
  for (auto it = header.begin(); it != header.end(); ++it) {
    const std::string& name = it.key();
    const nlohmann::json& v = it.value();
    if (name == "__metadata__") {
      if (!v.is_object()) throw file_error(path, "corrupt: __metadata__ is not an object");
      for (auto m = v.begin(); m != v.end(); ++m) {
        if (!m.value().is_string())
          throw file_error(path, "corrupt: metadata value of '" + m.key() + "' is not a string");
        st.metadata_[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    try {
      const std::string dt = v.at("dtype").get<std::string>();
      DType dtype;
      if (dt == "F32")
        dtype = DType::kF32;
      else if (dt == "F64")
        dtype = DType::kF64;
      else
        throw file_error(
            path, "tensor '" + name + "': dtype " + dt + " is not supported (only F32 and F64)");
      const nlohmann::json& js = v.at("shape");
      if (!js.is_array() || js.size() > static_cast<size_t>(ad::kMaxRank))
        throw file_error(path, "tensor '" + name + "': shape must be an array of rank <= 4");
      ad::Shape shape;
      shape.rank = static_cast<int>(js.size());
      for (int i = 0; i < shape.rank; ++i) {
        const int64_t d = js[i].get<int64_t>();
        if (d < 0) throw file_error(path, "tensor '" + name + "': negative dimension");
        shape.dim[i] = d;
      }
      const nlohmann::json& off = v.at("data_offsets");
      if (!off.is_array() || off.size() != 2)
        throw file_error(path, "tensor '" + name + "': data_offsets must be [begin, end]");
      const uint64_t b = off[0].get<uint64_t>(), e = off[1].get<uint64_t>();
      if (e < b) throw file_error(path, "corrupt: tensor '" + name + "' has end < begin");
      if (e > data_size)
        throw file_error(path, "truncated: tensor '" + name + "' ends at data byte " +
                                   std::to_string(e) + " but the file holds " +
                                   std::to_string(data_size) + " data bytes");
      const uint64_t want = static_cast<uint64_t>(shape.numel()) * dtype_size(dtype);
      if (e - b != want)
        throw file_error(path, "corrupt: tensor '" + name + "' of shape " + shape.str() + " " + dt +
                                   " needs " + std::to_string(want) + " bytes, offsets give " +
                                   std::to_string(e - b));
      ranges.emplace_back(b, e, name);
      st.tensors_[name] = Entry{dtype, shape, {}};
    } catch (const nlohmann::json::exception& ex) {
      throw file_error(path, "corrupt: entry '" + name + "' is malformed (" + ex.what() + ")");
    }
  }
  std::sort(ranges.begin(), ranges.end());
  uint64_t expect = 0;
  for (const auto& [b, e, name] : ranges) {
    if (b != expect)
      throw file_error(path, "corrupt: tensor '" + name + "' starts at data byte " +
                                 std::to_string(b) + ", expected " + std::to_string(expect) +
                                 " (hole or overlap)");
    expect = e;
  }
  if (expect != data_size)
    throw file_error(path, "corrupt: " + std::to_string(data_size - expect) +
                               " trailing bytes after the last tensor");
  std::vector<unsigned char> data(data_size);
  f.read(reinterpret_cast<char*>(data.data()), static_cast<std::streamsize>(data_size));
  if (!f) throw file_error(path, "read error in the data");
  for (const auto& [b, e, name] : ranges)
    st.tensors_[name].bytes.assign(data.begin() + static_cast<std::ptrdiff_t>(b),
                                   data.begin() + static_cast<std::ptrdiff_t>(e));
  return st;
}

}  // namespace symflow::nn
