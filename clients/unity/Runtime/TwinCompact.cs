// The compact twin encoding, "grasplook.msgpack" (docs/protocol.md, "Compact encoding"): the
// kit's half of grasplook/twin/compact.py and grasplook/twin/deltas.py. No sockets here, and no
// JSON library: the part of MessagePack the server sends is read by the small reader below
// (maps, arrays, strings, integers, float32/64, booleans, nil, bin), so nothing is vendored.
//
//   object message = CompactCodec.Decode(bytes);              // Dictionary<string, object>, ...
//   var state = decoder.Apply((Dictionary<string, object>)message);   // a whole state, or null
//   string json = CompactCodec.ToJson(state);                 // the JSON form, for TwinMessages.cs
//
// Video frames on a compact connection come as GLVP parts; FramePartAssembler puts them back
// together as GLV1 frames for VideoFrame.TryParse.

using System;
using System.Collections.Generic;
using System.Globalization;
using System.Text;

namespace GraspLook.Twin
{
    public static class CompactCodec
    {
        public const string SubProtocol = "grasplook.msgpack";

        /// Interned map keys, index -> name: grasplook/twin/compact.py KEYS (append-only).
        public static readonly string[] Keys =
        {
            "type", "seq", "t", "full", "robot", "teleop", "objects", "perception", "trial", "removed",
            "connected", "q", "tcp", "gripper", "gripper_object", "gripper_connected", "mode", "safety",
            "program_ready", "program_stopped_by_user",
            "engaged", "scale", "locks", "target", "hold_reason", "force", "haptic_n", "base_n", "gripper_n",
            "following", "limit", "following_error_m", "input",
            "id", "class", "score", "position", "distance_bbox", "distance_mask", "age", "visible", "stale",
            "enabled", "reason", "state", "detector", "weights", "source", "fps", "frames", "tracks",
            "latency_ms", "inference_ms", "centering_ms", "frames_without_pose", "restarts", "last_error",
        };

        /// A GLV1 video frame or a GLVP part rather than a compact message (always a map).
        public static bool IsVideo(byte[] data)
        {
            return data != null && data.Length >= 4 && data[0] == (byte)'G' && data[1] == (byte)'L' && data[2] == (byte)'V'
                   && (data[3] == (byte)'1' || data[3] == (byte)'P');
        }

        /// One compact message: a Dictionary<string, object> whose values are Dictionary, List<object>,
        /// long, double, string, bool, byte[] or null. Throws FormatException on bytes it cannot read.
        public static Dictionary<string, object> Decode(byte[] data)
        {
            int at = 0;
            var message = Read(data, ref at, 0) as Dictionary<string, object>;
            if (message == null) throw new FormatException("a compact twin message must be a map");
            return message;
        }

        private static object Read(byte[] d, ref int at, int depth)
        {
            if (depth > 64) throw new FormatException("nested too deeply");
            byte b = Byte(d, ref at);
            if (b <= 0x7f) return (long)b;
            if (b >= 0xe0) return (long)(sbyte)b;
            if ((b & 0xf0) == 0x80) return Map(d, ref at, b & 0x0f, depth);
            if ((b & 0xf0) == 0x90) return Array(d, ref at, b & 0x0f, depth);
            if ((b & 0xe0) == 0xa0) return Str(d, ref at, b & 0x1f);
            switch (b)
            {
                case 0xc0: return null;
                case 0xc2: return false;
                case 0xc3: return true;
                case 0xc4: return Bin(d, ref at, (int)UInt(d, ref at, 1));
                case 0xc5: return Bin(d, ref at, (int)UInt(d, ref at, 2));
                case 0xc6: return Bin(d, ref at, (int)UInt(d, ref at, 4));
                case 0xca: return (double)BitConverter.ToSingle(BigEndian(d, ref at, 4), 0);
                case 0xcb: return BitConverter.ToDouble(BigEndian(d, ref at, 8), 0);
                case 0xcc: return (long)UInt(d, ref at, 1);
                case 0xcd: return (long)UInt(d, ref at, 2);
                case 0xce: return (long)UInt(d, ref at, 4);
                case 0xcf: return (long)UInt(d, ref at, 8);
                case 0xd0: return (long)(sbyte)UInt(d, ref at, 1);
                case 0xd1: return (long)(short)UInt(d, ref at, 2);
                case 0xd2: return (long)(int)UInt(d, ref at, 4);
                case 0xd3: return (long)UInt(d, ref at, 8);
                case 0xd9: return Str(d, ref at, (int)UInt(d, ref at, 1));
                case 0xda: return Str(d, ref at, (int)UInt(d, ref at, 2));
                case 0xdb: return Str(d, ref at, (int)UInt(d, ref at, 4));
                case 0xdc: return Array(d, ref at, (int)UInt(d, ref at, 2), depth);
                case 0xdd: return Array(d, ref at, (int)UInt(d, ref at, 4), depth);
                case 0xde: return Map(d, ref at, (int)UInt(d, ref at, 2), depth);
                case 0xdf: return Map(d, ref at, (int)UInt(d, ref at, 4), depth);
                default: throw new FormatException($"MessagePack type 0x{b:x2} is not used by the twin");
            }
        }

        private static Dictionary<string, object> Map(byte[] d, ref int at, int n, int depth)
        {
            var map = new Dictionary<string, object>(n);
            for (int i = 0; i < n; i++)
            {
                object key = Read(d, ref at, depth + 1);
                string name = key is long && (long)key >= 0 && (long)key < Keys.Length ? Keys[(long)key]
                            : Convert.ToString(key, CultureInfo.InvariantCulture);   // an index this kit does not know
                map[name] = Read(d, ref at, depth + 1);
            }
            return map;
        }

        private static List<object> Array(byte[] d, ref int at, int n, int depth)
        {
            if (n > d.Length - at) throw new FormatException("array longer than the message");
            var list = new List<object>(n);
            for (int i = 0; i < n; i++) list.Add(Read(d, ref at, depth + 1));
            return list;
        }

        private static string Str(byte[] d, ref int at, int n)
        {
            Need(d, at, n);
            string s = Encoding.UTF8.GetString(d, at, n);
            at += n;
            return s;
        }

        private static byte[] Bin(byte[] d, ref int at, int n)
        {
            Need(d, at, n);
            var bytes = new byte[n];
            Buffer.BlockCopy(d, at, bytes, 0, n);
            at += n;
            return bytes;
        }

        private static byte Byte(byte[] d, ref int at)
        {
            Need(d, at, 1);
            return d[at++];
        }

        private static ulong UInt(byte[] d, ref int at, int n)
        {
            Need(d, at, n);
            ulong v = 0;
            for (int i = 0; i < n; i++) v = (v << 8) | d[at++];
            return v;
        }

        private static byte[] BigEndian(byte[] d, ref int at, int n)
        {
            Need(d, at, n);
            var bytes = new byte[n];
            Buffer.BlockCopy(d, at, bytes, 0, n);
            at += n;
            if (BitConverter.IsLittleEndian) System.Array.Reverse(bytes);
            return bytes;
        }

        private static void Need(byte[] d, int at, int n)
        {
            if (n < 0 || at + n > d.Length) throw new FormatException("message cut short");
        }

        /// The JSON text of a decoded message (for JObject.Parse and TwinMessages.cs's classes).
        public static string ToJson(object value)
        {
            var sb = new StringBuilder();
            Write(sb, value);
            return sb.ToString();
        }

        private static void Write(StringBuilder sb, object v)
        {
            if (v == null) { sb.Append("null"); return; }
            if (v is bool) { sb.Append((bool)v ? "true" : "false"); return; }
            if (v is long) { sb.Append(((long)v).ToString(CultureInfo.InvariantCulture)); return; }
            if (v is double)
            {
                double x = (double)v;
                sb.Append(double.IsNaN(x) || double.IsInfinity(x) ? "null" : x.ToString("R", CultureInfo.InvariantCulture));
                return;
            }
            if (v is string) { WriteString(sb, (string)v); return; }
            if (v is byte[]) { WriteString(sb, Convert.ToBase64String((byte[])v)); return; }
            var map = v as Dictionary<string, object>;
            if (map != null)
            {
                sb.Append('{');
                bool first = true;
                foreach (var kv in map)
                {
                    if (!first) sb.Append(',');
                    first = false;
                    WriteString(sb, kv.Key);
                    sb.Append(':');
                    Write(sb, kv.Value);
                }
                sb.Append('}');
                return;
            }
            var list = v as List<object>;
            if (list != null)
            {
                sb.Append('[');
                for (int i = 0; i < list.Count; i++)
                {
                    if (i > 0) sb.Append(',');
                    Write(sb, list[i]);
                }
                sb.Append(']');
                return;
            }
            throw new FormatException($"cannot write {v.GetType().Name} as JSON");
        }

        private static void WriteString(StringBuilder sb, string s)
        {
            sb.Append('"');
            foreach (char c in s)
            {
                if (c == '"' || c == '\\') sb.Append('\\').Append(c);
                else if (c < 0x20) sb.Append("\\u").Append(((int)c).ToString("x4"));
                else sb.Append(c);
            }
            sb.Append('"');
        }
    }

    /// The client's half of the compact stream: state deltas and objects messages in, whole states out.
    public sealed class CompactDeltaDecoder
    {
        private Dictionary<string, object> _state;
        private readonly SortedDictionary<long, KeyValuePair<Dictionary<string, object>, double>> _objects =
            new SortedDictionary<long, KeyValuePair<Dictionary<string, object>, double>>();

        /// The whole state (objects included, each age brought up to the state's t) for a "state"
        /// message; null for an "objects" message (it updates the table) or any other.
        public Dictionary<string, object> Apply(Dictionary<string, object> message)
        {
            object kind;
            message.TryGetValue("type", out kind);
            if ((kind as string) == "objects")
            {
                double t = Number(message, "t");
                if (Flag(message, "full")) _objects.Clear();
                object list;
                if (message.TryGetValue("objects", out list) && list is List<object>)
                    foreach (var item in (List<object>)list)
                    {
                        var record = item as Dictionary<string, object>;
                        if (record != null && record.ContainsKey("id") && record["id"] is long)
                            _objects[(long)record["id"]] = new KeyValuePair<Dictionary<string, object>, double>(record, t);
                    }
                object removed;
                if (message.TryGetValue("removed", out removed) && removed is List<object>)
                    foreach (var id in (List<object>)removed)
                        if (id is long) _objects.Remove((long)id);
                return null;
            }
            if ((kind as string) != "state") return null;
            var delta = new Dictionary<string, object>(message);
            delta.Remove("full");
            if (Flag(message, "full") || _state == null) _state = delta;
            else Merge(_state, delta);
            var view = (Dictionary<string, object>)Copy(_state);
            double now = Number(view, "t");
            var objects = new List<object>();
            foreach (var entry in _objects.Values)
            {
                var record = (Dictionary<string, object>)Copy(entry.Key);
                double age = Number(record, "age") + Math.Max(0.0, now - entry.Value);
                record["age"] = Math.Round(age, 4);
                objects.Add(record);
            }
            view["objects"] = objects;
            return view;
        }

        private static void Merge(Dictionary<string, object> into, Dictionary<string, object> delta)
        {
            foreach (var kv in delta)
            {
                object current;
                var inner = kv.Value as Dictionary<string, object>;
                if (inner != null && into.TryGetValue(kv.Key, out current) && current is Dictionary<string, object>)
                    Merge((Dictionary<string, object>)current, inner);
                else
                    into[kv.Key] = kv.Value;
            }
        }

        private static object Copy(object v)
        {
            var map = v as Dictionary<string, object>;
            if (map != null)
            {
                var copy = new Dictionary<string, object>(map.Count);
                foreach (var kv in map) copy[kv.Key] = Copy(kv.Value);
                return copy;
            }
            var list = v as List<object>;
            if (list != null)
            {
                var copy = new List<object>(list.Count);
                foreach (var item in list) copy.Add(Copy(item));
                return copy;
            }
            return v;
        }

        private static double Number(Dictionary<string, object> m, string key)
        {
            object v;
            if (!m.TryGetValue(key, out v) || v == null) return 0.0;
            return v is long ? (long)v : v is double ? (double)v : 0.0;
        }

        private static bool Flag(Dictionary<string, object> m, string key)
        {
            object v;
            return m.TryGetValue(key, out v) && v is bool && (bool)v;
        }
    }

    /// GLVP parts in (little-endian <4sHIHH: "GLVP", camera, frame number, part index, part count;
    /// then a slice of the GLV1 frame), whole GLV1 frames out; a newer frame drops an unfinished one.
    public sealed class FramePartAssembler
    {
        private sealed class Open { public uint Number; public int Count; public List<byte[]> Parts = new List<byte[]>(); }

        private readonly Dictionary<int, Open> _open = new Dictionary<int, Open>();
        public int Incomplete { get; private set; }

        public static bool IsPart(byte[] d)
        {
            return d != null && d.Length >= 14 && d[0] == (byte)'G' && d[1] == (byte)'L' && d[2] == (byte)'V' && d[3] == (byte)'P';
        }

        /// The whole GLV1 frame once its last part is in, else null.
        public byte[] Add(byte[] d)
        {
            if (!IsPart(d)) return null;
            int camera = d[4] | (d[5] << 8);
            uint number = (uint)(d[6] | (d[7] << 8) | (d[8] << 16) | (d[9] << 24));
            int index = d[10] | (d[11] << 8), count = d[12] | (d[13] << 8);
            if (count == 0 || index >= count) return null;
            Open current;
            if (!_open.TryGetValue(camera, out current) || current.Number != number)
            {
                if (current != null) Incomplete++;
                _open.Remove(camera);
                if (index != 0) return null;   // joined or lost mid-frame: wait for the next one
                current = new Open { Number = number, Count = count };
                _open[camera] = current;
            }
            if (index != current.Parts.Count || count != current.Count)
            {
                _open.Remove(camera);
                Incomplete++;
                return null;
            }
            var part = new byte[d.Length - 14];
            Buffer.BlockCopy(d, 14, part, 0, part.Length);
            current.Parts.Add(part);
            if (current.Parts.Count < count) return null;
            _open.Remove(camera);
            int size = 0;
            foreach (var p in current.Parts) size += p.Length;
            var whole = new byte[size];
            int at = 0;
            foreach (var p in current.Parts) { Buffer.BlockCopy(p, 0, whole, at, p.Length); at += p.Length; }
            return whole;
        }
    }
}
