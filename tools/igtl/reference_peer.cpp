// The OpenIGTLink reference library (Debian's libopenigtlink-dev, 1.11) as
// a peer of sonoservo-igtl, over files: `write DIR` packs TRANSFORM, IMAGE,
// STATUS, STRING and NDARRAY messages; `read FILE...` unpacks each with the
// library's CRC check and prints its content on one line. Built and run by
// tools/igtl/conformance.sh.
#include <igtlImageMessage.h>
#include <igtlMessageHeader.h>
#include <igtlNDArrayMessage.h>
#include <igtlStatusMessage.h>
#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_header.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

static void save(const std::string& path, igtl::MessageBase* m) {
  std::ofstream f(path, std::ios::binary);
  f.write(static_cast<const char*>(m->GetPackPointer()), m->GetPackSize());
}

static int write_all(const std::string& dir) {
  auto t = igtl::TransformMessage::New();
  t->SetDeviceName("ProbeToBase");
  igtl::Matrix4x4 m = {{0, -1, 0, 10.5f}, {1, 0, 0, -20.25f}, {0, 0, 1, 30}, {0, 0, 0, 1}};
  t->SetMatrix(m);
  t->SetTimeStamp(1000, 0x80000000u);
  t->Pack();
  save(dir + "/cpp_transform.bin", t);

  auto img = igtl::ImageMessage::New();
  img->SetDeviceName("Image");
  img->SetDimensions(4, 3, 1);
  img->SetSpacing(0.1f, 0.2f, 1.0f);
  img->SetOrigin(1.0f, 2.0f, 3.0f);
  img->SetScalarTypeToUint8();
  img->SetTimeStamp(1000, 0);
  img->AllocateScalars();
  auto* px = static_cast<unsigned char*>(img->GetScalarPointer());
  for (int i = 0; i < 12; ++i) px[i] = static_cast<unsigned char>(i);
  img->Pack();
  save(dir + "/cpp_image.bin", img);

  auto s = igtl::StatusMessage::New();
  s->SetDeviceName("Status");
  s->SetCode(igtl::StatusMessage::STATUS_OK);
  s->SetSubCode(-5);
  s->SetErrorName("OK");
  s->SetStatusString("probe stopped");
  s->SetTimeStamp(1000, 0);
  s->Pack();
  save(dir + "/cpp_status.bin", s);

  auto str = igtl::StringMessage::New();
  str->SetDeviceName("Text");
  str->SetEncoding(3);
  str->SetString("probe on tissue");
  str->SetTimeStamp(1000, 0);
  str->Pack();
  save(dir + "/cpp_string.bin", str);

  auto nd = igtl::NDArrayMessage::New();
  nd->SetDeviceName("ProbeTwist");
  igtl::Array<igtlFloat64> a;
  igtl::ArrayBase::IndexType size(1, 6);
  a.SetSize(size);
  igtlFloat64 v[6] = {0.01, -0.02, 0.0, 0.1, 0.0, -0.25};
  a.SetArray(v);
  nd->SetArray(igtl::NDArrayMessage::TYPE_FLOAT64, &a);
  nd->SetTimeStamp(1000, 0);
  nd->Pack();
  save(dir + "/cpp_ndarray.bin", nd);
  return 0;
}

// Unpacks `path` with the CRC checked; prints `TYPE device values...`.
static int read_one(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::vector<char> buf((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (buf.size() < IGTL_HEADER_SIZE) {
    std::printf("%s: short\n", path.c_str());
    return 1;
  }
  auto h = igtl::MessageHeader::New();
  h->InitPack();
  std::memcpy(h->GetPackPointer(), buf.data(), IGTL_HEADER_SIZE);
  h->Unpack();
  std::string type = h->GetDeviceType();
  igtl::MessageBase::Pointer msg;
  if (type == "TRANSFORM") msg = igtl::TransformMessage::New();
  else if (type == "IMAGE") msg = igtl::ImageMessage::New();
  else if (type == "STATUS") msg = igtl::StatusMessage::New();
  else if (type == "STRING") msg = igtl::StringMessage::New();
  else if (type == "NDARRAY") msg = igtl::NDArrayMessage::New();
  else {
    std::printf("%s: unknown type %s\n", path.c_str(), type.c_str());
    return 1;
  }
  msg->SetMessageHeader(h);
  msg->AllocatePack();
  if (buf.size() != IGTL_HEADER_SIZE + static_cast<size_t>(msg->GetPackBodySize())) {
    std::printf("%s: body size mismatch\n", path.c_str());
    return 1;
  }
  std::memcpy(msg->GetPackBodyPointer(), buf.data() + IGTL_HEADER_SIZE, msg->GetPackBodySize());
  if (!(msg->Unpack(1) & igtl::MessageHeader::UNPACK_BODY)) {
    std::printf("%s: unpack or CRC failed\n", path.c_str());
    return 1;
  }
  std::printf("%s %s", type.c_str(), h->GetDeviceName());
  if (type == "TRANSFORM") {
    igtl::Matrix4x4 m;
    static_cast<igtl::TransformMessage*>(msg.GetPointer())->GetMatrix(m);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) std::printf(" %g", m[r][c]);
  } else if (type == "IMAGE") {
    auto* img = static_cast<igtl::ImageMessage*>(msg.GetPointer());
    int d[3];
    float sp[3], o[3];
    img->GetDimensions(d);
    img->GetSpacing(sp);
    img->GetOrigin(o);
    std::printf(" %d %d %d %g %g %g %g %g %g", d[0], d[1], d[2], sp[0], sp[1], sp[2], o[0], o[1], o[2]);
    auto* px = static_cast<unsigned char*>(img->GetScalarPointer());
    for (int i = 0; i < d[0] * d[1] * d[2]; ++i) std::printf(" %d", px[i]);
  } else if (type == "STATUS") {
    auto* s = static_cast<igtl::StatusMessage*>(msg.GetPointer());
    std::printf(" %d %lld %s|%s", s->GetCode(), static_cast<long long>(s->GetSubCode()),
                s->GetErrorName(), s->GetStatusString());
  } else if (type == "STRING") {
    std::printf(" %s", static_cast<igtl::StringMessage*>(msg.GetPointer())->GetString());
  } else {
    auto* a = static_cast<igtl::NDArrayMessage*>(msg.GetPointer())->GetArray();
    auto* v = static_cast<igtlFloat64*>(a->GetRawArray());
    for (unsigned i = 0; i < a->GetRawArraySize() / sizeof(igtlFloat64); ++i) std::printf(" %g", v[i]);
  }
  std::printf("\n");
  return 0;
}

int main(int argc, char** argv) {
  if (argc >= 3 && std::string(argv[1]) == "write") return write_all(argv[2]);
  if (argc >= 3 && std::string(argv[1]) == "read") {
    int bad = 0;
    for (int i = 2; i < argc; ++i) bad |= read_one(argv[i]);
    return bad;
  }
  std::fprintf(stderr, "usage: reference_peer write DIR | read FILE...\n");
  return 2;
}
