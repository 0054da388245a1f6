"""sensor_msgs/Image <-> numpy without cv_bridge (ROS-free: any object with the Image fields).

rgb_from_msg: rgb8, bgr8, rgba8, bgra8 -> HxWx3 uint8 RGB. mono_from_msg: mono8 -> HxW uint8.
depth_from_msg: 32FC1 (m) or 16UC1 / mono16 (mm) -> HxW float32 m (0 and NaN stay invalid). Row padding (`step`) and byte order
(`is_bigendian`) are honoured; anything else raises ValueError naming the encoding.
"""
import numpy as np

_COLOUR_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}


def _rows(msg, row_bytes):
    if msg.step < row_bytes or len(msg.data) < msg.step * msg.height:
        raise ValueError("image data too short (step and size do not fit): %d bytes for %dx%d, step %d"
                         % (len(msg.data), msg.width, msg.height, msg.step))
    return np.frombuffer(msg.data, np.uint8, count=msg.step * msg.height).reshape(
        msg.height, msg.step)[:, :row_bytes]


def rgb_from_msg(msg):
    enc = msg.encoding.lower()
    ch = _COLOUR_CHANNELS.get(enc)
    if ch is None:
        raise ValueError("unsupported colour encoding '%s' (rgb8, bgr8, rgba8, bgra8)" % msg.encoding)
    img = _rows(msg, msg.width * ch).reshape(msg.height, msg.width, ch)
    img = img[:, :, 2::-1] if enc.startswith("bgr") else img[:, :, :3]
    return np.ascontiguousarray(img)


def mono_from_msg(msg):
    if msg.encoding.lower() != "mono8":
        raise ValueError("unsupported grey encoding '%s' (mono8)" % msg.encoding)
    return np.ascontiguousarray(_rows(msg, msg.width))


def depth_from_msg(msg):
    if msg.encoding == "32FC1":
        dt, scale = np.dtype(np.float32), None
    elif msg.encoding in ("16UC1", "mono16"):
        dt, scale = np.dtype(np.uint16), np.float32(0.001)
    else:
        raise ValueError("unsupported depth encoding '%s' (32FC1 m, 16UC1 mm)" % msg.encoding)
    dt = dt.newbyteorder(">" if msg.is_bigendian else "<")
    d = _rows(msg, msg.width * dt.itemsize).copy().view(dt).reshape(msg.height, msg.width)
    return d.astype(np.float32) if scale is None else d.astype(np.float32) * scale


def rgb_to_msg_fields(rgb):
    """(height, width, encoding, is_bigendian, step, data) of an rgb8 image."""
    h, w = rgb.shape[:2]
    return dict(height=h, width=w, encoding="rgb8", is_bigendian=0, step=w * 3,
                data=np.ascontiguousarray(rgb, dtype=np.uint8).tobytes())
