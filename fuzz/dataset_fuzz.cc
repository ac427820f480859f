// Fuzz target: the demonstration loader's checks on top of HDF5 (fm::load_dataset,
// flowmatch/dataset.h). libhdf5 itself is not ours to fuzz, so the input bytes do not become the
// file: they drive a generator (FuzzedDataProvider) that writes a structurally wrong but valid
// HDF5 file with the HDF5 C API, which is then loaded. Every field of the layout of
// docs/formats.md can come out right (the default: an input of zero bytes is a valid file) or
// wrong: missing, of another type or rank, with other dimensions, dtypes (float64, int32,
// strings), non-finite values, huge unwritten (chunked) extents, demonstration groups out of
// order or out of range, a group where a dataset belongs, counts and attributes that disagree.
//
// A rejected file must be a std::runtime_error ("<file>: <field>: <what>", the documented error);
// anything else escaping, a crash, a hang or a sanitizer report is a finding. An accepted file
// must pass DemoDataset::validate() and hold reflections that are involutions (g_r^2 = e).
#include <fuzzer/FuzzedDataProvider.h>
#include <hdf5.h>
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "flowmatch/dataset.h"
#include "fuzz/fuzz_util.h"

namespace {

using namespace symflow;

// Owns an HDF5 identifier.
struct Id {
  hid_t id = -1;
  herr_t (*close)(hid_t) = nullptr;
  Id(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  Id(const Id&) = delete;
  Id& operator=(const Id&) = delete;
  ~Id() {
    if (id >= 0) close(id);
  }
  operator hid_t() const { return id; }
};

class Generator {
 public:
  explicit Generator(FuzzedDataProvider& p) : p_(p) {}

  // Writes the whole file; returns false if HDF5 refused something the generator asked for.
  bool write(const std::string& path) {
    Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    H5Pset_fclose_degree(fapl, H5F_CLOSE_STRONG);
    Id f(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl), H5Fclose);
    if (f < 0) return false;
    root_attributes(f);
    switch (wrong(2)) {
      case 0:
        data_group(f);
        break;
      case 1:
        matrix(f, "data", 2, 2);  // a dataset where the group belongs
        break;
      default:
        break;  // no /data
    }
    return ok_;
  }

 private:
  // 0 ("as write_dataset() writes it") most of the time and whenever the input is used up, else
  // one of the n ways of getting it wrong, 1..n.
  int wrong(int n) {
    const uint8_t b = p_.ConsumeIntegral<uint8_t>();
    last_ = b < 224 ? 0 : 1 + (b - 224) % n;
    return last_;
  }
  std::string text(size_t max_len) { return p_.ConsumeRandomLengthString(max_len); }

  void note(herr_t r) {
    if (r < 0) ok_ = false;
  }

  // ---- attributes ---------------------------------------------------------------------------
  // Strings: variable-length UTF-8 (right), fixed-length, a 2-element array, a 2-D array, a
  // number instead, or a null dataspace.
  void string_attr(hid_t loc, const char* name, const std::vector<std::string>& v, bool scalar) {
    switch (wrong(5)) {
      case 0:
        return vlen_strings(loc, name, v, scalar ? 0 : 1);
      case 1: {  // fixed-length strings
        size_t len = 1;
        for (const auto& s : v) len = std::max(len, s.size());
        Id type(H5Tcopy(H5T_C_S1), H5Tclose);
        note(H5Tset_size(type, len));
        std::vector<char> buf(len * std::max<size_t>(v.size(), 1), '\0');
        for (size_t i = 0; i < v.size(); ++i) std::copy(v[i].begin(), v[i].end(), &buf[i * len]);
        hsize_t n = v.size();
        Id space(scalar && v.size() == 1 ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr),
                 H5Sclose);
        Id a(H5Acreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
        if (a >= 0) note(H5Awrite(a, type, buf.data()));
        return;
      }
      case 2: {  // one string too many or too few
        std::vector<std::string> w = v;
        if (p_.ConsumeBool() || w.empty())
          w.push_back(text(8));
        else
          w.pop_back();
        return vlen_strings(loc, name, w, 1);
      }
      case 3:
        return vlen_strings(loc, name, v, 2);
      case 4:
        return int_attr_raw(loc, name, H5T_STD_I32LE, {7}, true);
      default: {
        Id type(H5Tcopy(H5T_C_S1), H5Tclose);
        note(H5Tset_size(type, H5T_VARIABLE));
        Id space(H5Screate(H5S_NULL), H5Sclose);
        Id a(H5Acreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
        return;
      }
    }
  }
  // rank 0 (scalar), 1 (v.size() entries) or 2 (1 x v.size()).
  void vlen_strings(hid_t loc, const char* name, const std::vector<std::string>& v, int rank) {
    Id type(H5Tcopy(H5T_C_S1), H5Tclose);
    note(H5Tset_size(type, H5T_VARIABLE));
    note(H5Tset_cset(type, H5T_CSET_UTF8));
    hsize_t dims[2] = {rank == 2 ? 1 : v.size(), v.size()};
    if (rank == 0 && v.size() != 1) rank = 1;
    Id space(rank == 0   ? H5Screate(H5S_SCALAR)
             : rank == 1 ? H5Screate_simple(1, dims, nullptr)
                         : H5Screate_simple(2, dims, nullptr),
             H5Sclose);
    Id a(H5Acreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (a < 0) return note(-1);
    std::vector<const char*> ptrs;
    for (const auto& s : v) ptrs.push_back(s.c_str());
    if (!ptrs.empty()) note(H5Awrite(a, type, ptrs.data()));
  }
  void int_attr_raw(hid_t loc, const char* name, hid_t file_type, const std::vector<int64_t>& v,
                    bool scalar) {
    hsize_t n = v.size();
    Id space(scalar && n == 1 ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr), H5Sclose);
    Id a(H5Acreate2(loc, name, file_type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (a < 0) return note(-1);
    if (n) note(H5Awrite(a, H5T_NATIVE_INT64, v.data()));
  }
  // Integers: int64 (or the width the format gives) right; another width, a float type, a
  // string, the wrong count, a null dataspace, or an arbitrary value.
  void int_attr(hid_t loc, const char* name, hid_t file_type, std::vector<int64_t> v, bool scalar) {
    switch (wrong(6)) {
      case 0:
        return int_attr_raw(loc, name, file_type, v, scalar);
      case 1: {
        static const hid_t widths[] = {H5T_STD_I8LE,  H5T_STD_U8LE,  H5T_STD_I16BE,
                                       H5T_STD_U32LE, H5T_STD_I64BE, H5T_STD_U64LE};
        return int_attr_raw(loc, name, widths[p_.ConsumeIntegralInRange(0, 5)], v, scalar);
      }
      case 2: {
        hsize_t n = v.size();
        Id space(scalar ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr), H5Sclose);
        Id a(H5Acreate2(loc, name, H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
        std::vector<double> d(v.begin(), v.end());
        if (a >= 0 && !d.empty()) note(H5Awrite(a, H5T_NATIVE_DOUBLE, d.data()));
        return;
      }
      case 3:
        return vlen_strings(loc, name, {std::to_string(v.empty() ? 0 : v[0])}, 0);
      case 4:
        if (p_.ConsumeBool() || v.empty())
          v.push_back(p_.ConsumeIntegral<int64_t>());
        else
          v.pop_back();
        return int_attr_raw(loc, name, file_type, v, false);
      case 5: {
        Id space(H5Screate(H5S_NULL), H5Sclose);
        Id a(H5Acreate2(loc, name, file_type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
        return;
      }
      default:
        if (!v.empty())
          v[p_.ConsumeIntegralInRange<size_t>(0, v.size() - 1)] = p_.ConsumeIntegral<int64_t>();
        return int_attr_raw(loc, name, file_type, v, scalar);
    }
  }
  // An attribute that is right, or missing (with probability 1/8 when the input says so).
  bool present() { return wrong(8) != 1; }

  // ---- the task's reflection ----------------------------------------------------------------
  // A random involution on n entries (pairs swapped, the rest fixed) with random signs, or a
  // permutation with a 3-cycle (not an involution), out-of-range or repeated entries, or an
  // entry that only fits 64 bits.
  void reflection(hid_t root, const std::string& prefix, int n) {
    std::vector<int64_t> perm(n), sign(n);
    for (int i = 0; i < n; ++i) perm[i] = i, sign[i] = p_.ConsumeBool() ? 1 : -1;
    for (int i = 0; i + 1 < n; ++i)
      if (p_.ConsumeBool()) {
        const int j = p_.ConsumeIntegralInRange(i + 1, n - 1);
        if (perm[i] == i && perm[j] == j) {
          std::swap(perm[i], perm[j]);
          sign[j] = sign[i];  // (P^2)_ii = s_i s_j must be +1
        }
      }
    switch (wrong(5)) {
      case 1:
        if (n >= 3) perm[0] = 1, perm[1] = 2, perm[2] = 0, sign[0] = sign[1] = sign[2] = 1;
        break;
      case 2:
        if (n >= 1) perm[p_.ConsumeIntegralInRange(0, n - 1)] = p_.ConsumeIntegral<int64_t>();
        break;
      case 3:
        if (n >= 1) perm[p_.ConsumeIntegralInRange(0, n - 1)] = (int64_t(1) << 32) + 1;
        break;
      case 4:
        if (n >= 1) sign[p_.ConsumeIntegralInRange(0, n - 1)] = p_.ConsumeIntegralInRange(-3, 3);
        break;
      case 5:
        if (n >= 2) sign[0] = -sign[perm[0]];  // (P^2)_00 = -1 when perm[0] != 0
        break;
      default:
        break;
    }
    if (present()) int_attr(root, (prefix + "_perm").c_str(), H5T_STD_I32LE, perm, false);
    if (present()) int_attr(root, (prefix + "_sign").c_str(), H5T_STD_I8LE, sign, false);
  }

  // ---- datasets -----------------------------------------------------------------------------
  // A (rows x cols) float32 dataset with small values from the input.
  void matrix(hid_t loc, const char* name, int rows, int cols) {
    std::vector<float> v(size_t(rows) * cols);
    for (float& x : v) x = float(p_.ConsumeIntegral<int8_t>()) / 16.0f;
    hid_t file_type = H5T_IEEE_F32LE, mem_type = H5T_NATIVE_FLOAT;
    int rank = 2;
    hsize_t dims[3] = {hsize_t(rows), hsize_t(cols), 1};
    Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    bool write_data = true;
    switch (wrong(11)) {
      case 1:  // float64 in the file (the loader converts, as for h5py's default)
        file_type = H5T_IEEE_F64LE;
        break;
      case 2:
        file_type = H5T_STD_I32LE;
        break;
      case 3:
        rank = p_.ConsumeBool() ? 1 : 3;
        if (rank == 1) dims[0] = v.size();
        break;
      case 4:
        dims[1] = hsize_t(std::max(0, cols + (p_.ConsumeBool() ? 1 : -1)));
        v.resize(dims[0] * dims[1]);
        break;
      case 5: {  // a non-finite element
        if (v.empty()) break;
        const float bad[] = {std::numeric_limits<float>::quiet_NaN(),
                             std::numeric_limits<float>::infinity(),
                             -std::numeric_limits<float>::infinity()};
        v[p_.ConsumeIntegralInRange<size_t>(0, v.size() - 1)] =
            bad[p_.ConsumeIntegralInRange(0, 2)];
        break;
      }
      case 6: {  // a huge extent that was never written (chunked: no storage is allocated)
        dims[0] = hsize_t(1) << p_.ConsumeIntegralInRange(20, 44);
        hsize_t chunk[2] = {16, hsize_t(std::max(cols, 1))};
        note(H5Pset_chunk(dcpl, 2, chunk));
        write_data = false;
        break;
      }
      case 7: {  // chunked and deflated, written (valid)
        hsize_t chunk[2] = {hsize_t(std::max(rows, 1)), hsize_t(std::max(cols, 1))};
        note(H5Pset_chunk(dcpl, 2, chunk));
        note(H5Pset_deflate(dcpl, 1));
        break;
      }
      case 8: {  // a value too large for float32, stored as float64
        file_type = H5T_IEEE_F64LE;
        std::vector<double> d(v.begin(), v.end());
        if (!d.empty()) d[p_.ConsumeIntegralInRange<size_t>(0, d.size() - 1)] = 1e300;
        Id space(H5Screate_simple(2, dims, nullptr), H5Sclose);
        Id ds(H5Dcreate2(loc, name, file_type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
              H5Dclose);
        if (ds < 0) return note(-1);
        if (!d.empty())
          note(H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, d.data()));
        return;
      }
      case 9: {  // a group where the dataset belongs
        Id g(H5Gcreate2(loc, name, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
        return;
      }
      case 10: {  // a string dataset
        Id type(H5Tcopy(H5T_C_S1), H5Tclose);
        note(H5Tset_size(type, 4));
        Id space(H5Screate_simple(2, dims, nullptr), H5Sclose);
        Id ds(H5Dcreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
        return;
      }
      case 11:  // missing
        return;
      default:
        break;
    }
    Id space(H5Screate_simple(rank, dims, nullptr), H5Sclose);
    if (space < 0) return note(-1);
    Id ds(H5Dcreate2(loc, name, file_type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose);
    if (ds < 0) return note(-1);
    const hsize_t numel = rank == 1 ? dims[0] : dims[0] * dims[1];
    if (write_data && !v.empty() && hsize_t(v.size()) == numel) {
      if (file_type == H5T_STD_I32LE) {
        std::vector<int32_t> iv(v.begin(), v.end());
        note(H5Dwrite(ds, H5T_NATIVE_INT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, iv.data()));
      } else {
        note(H5Dwrite(ds, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()));
      }
    }
  }

  // ---- layout -------------------------------------------------------------------------------
  void root_attributes(hid_t root) {
    d_obs_ = p_.ConsumeIntegralInRange(1, 6);
    d_act_ = p_.ConsumeIntegralInRange(1, 4);
    if (wrong(6) == 1) d_obs_ = 0;  // no observation names at all
    std::vector<std::string> obs_names, act_names;
    for (int i = 0; i < d_obs_; ++i) obs_names.push_back("o" + std::to_string(i) + text(4));
    for (int i = 0; i < d_act_; ++i) act_names.push_back("a" + std::to_string(i) + text(4));
    const std::string format = wrong(3) ? text(16) : "symflow-demos";
    if (present()) string_attr(root, "format", {format}, true);
    if (present()) int_attr(root, "format_version", H5T_STD_I32LE, {1}, true);
    if (present()) string_attr(root, "task", {text(12)}, true);
    if (present()) string_attr(root, "variant", {text(12)}, true);
    if (present()) string_attr(root, "obs_names", obs_names, false);
    if (present()) string_attr(root, "act_names", act_names, false);
    reflection(root, "obs", d_obs_);
    reflection(root, "act", d_act_);
  }

  void data_group(hid_t root) {
    Id data(H5Gcreate2(root, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    if (data < 0) return note(-1);
    const int n = p_.ConsumeIntegralInRange(0, 4);
    std::vector<int> rows(n);
    int64_t total = 0;
    for (int i = 0; i < n; ++i) total += rows[i] = p_.ConsumeIntegralInRange(1, 6);
    // The name index of each written group: 0..n-1 in order, or shuffled, shifted, or with a gap.
    std::vector<int> index(n);
    for (int i = 0; i < n; ++i) index[i] = i;
    switch (wrong(3)) {
      case 1:
        if (n >= 2) std::swap(index[0], index[n - 1]);  // written out of order (fine for HDF5)
        break;
      case 2:
        for (int& k : index) k += 1;  // demo_1..demo_n: demo_0 is missing
        break;
      case 3:
        if (n >= 1) index[n - 1] += 2;  // a gap before the last one
        break;
      default:
        break;
    }
    int64_t num_demos = n;
    switch (wrong(3)) {
      case 1:
        num_demos = n + 1;
        break;
      case 2:
        num_demos = n - 1;
        break;
      case 3:
        num_demos = p_.ConsumeBool() ? -1 : (int64_t(1) << 62);
        break;
      default:
        break;
    }
    if (present()) int_attr(data, "num_demos", H5T_STD_I64LE, {num_demos}, true);
    if (present()) int_attr(data, "total", H5T_STD_I64LE, {total}, true);
    for (int i = 0; i < n; ++i) demo(data, index[i], rows[i]);
  }

  void demo(hid_t data, int index, int rows) {
    const std::string name = "demo_" + std::to_string(index);
    Id g(H5Gcreate2(data, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    if (g < 0) return note(-1);
    const int act_rows = wrong(4) == 1 ? rows + 1 : last_ == 2 ? 0 : rows;
    matrix(g, "obs", rows, d_obs_);
    matrix(g, "actions", act_rows, d_act_);
    if (present()) int_attr(g, "num_samples", H5T_STD_I64LE, {rows}, true);
    if (present()) {
      // seed: uint64 in the file; int_attr's mutations give other widths and values.
      int_attr(g, "seed", H5T_STD_U64LE, {p_.ConsumeIntegralInRange<int64_t>(0, 1 << 30)}, true);
    }
    const char* configs[] = {"e", "g_r"};
    const std::string config = wrong(2) ? text(4) : configs[p_.ConsumeBool()];
    if (present()) string_attr(g, "config", {config}, true);
    if (present()) int_attr(g, "success", H5T_STD_U8LE, {p_.ConsumeBool() ? 1 : 0}, true);
  }

  FuzzedDataProvider& p_;
  int last_ = 0;
  bool ok_ = true;
  int d_obs_ = 1, d_act_ = 1;
};

// The one file every execution writes and loads: in memory (/dev/shm) when there is one,
// unique to the process, removed at exit.
const std::string& scratch_file() {
  namespace fs = std::filesystem;
  static const std::string path = [] {
    const fs::path dir =
        fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    return (dir / ("symflow_fuzz_dataset_" + std::to_string(::getpid()) + ".h5")).string();
  }();
  return path;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // the generator's own HDF5 errors stay quiet
  // HDF5 allocates its ~2 MB metadata cache per open file from its free lists; with the default
  // list limits the block goes back to the system on close and every execution page-faults it
  // in again (under ASan, a fresh mapping each time): unlimited lists make it ~10x faster.
  H5set_free_list_limits(-1, -1, -1, -1, -1, -1);
  // The path first: statics are destroyed in reverse order of construction and registration,
  // so it must exist before the handler that uses it at exit is registered.
  scratch_file();
  std::atexit([] { std::remove(scratch_file().c_str()); });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = scratch_file();
  FuzzedDataProvider p(data, size);
  {
    Generator g(p);
    if (!g.write(path)) return 0;  // HDF5 refused what the generator asked for: nothing to load
  }
  fm::DemoDataset ds;
  try {
    ds = fm::load_dataset(path);
  } catch (const std::runtime_error& e) {
    fuzz::rejected(e.what());
    return 0;  // rejected with the documented error
  }
  fuzz::accepted(std::to_string(ds.episodes.size()) + " episodes");
  try {
    ds.validate(path);
  } catch (const std::invalid_argument& e) {
    fuzz::finding(std::string("load_dataset accepted a file that validate() rejects: ") + e.what());
  }
  if (!ds.obs_reflection.is_involution() || !ds.act_reflection.is_involution())
    fuzz::finding("load_dataset accepted a reflection that is not an involution");
  return 0;
}
